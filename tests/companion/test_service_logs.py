"""The service's bounded logs (:class:`companion.logs.SortieLogs`): one directory per sortie, the
oldest deleted beyond the count and the total size, never the one being written, nothing cut
inside a sortie; the service's text log rotated by size."""

import logging

from companion.logs import SortieLogs


def fill(logs: SortieLogs, n_bytes: int):
    run = logs.open_sortie()
    assert run.ticks is not None and run.directory is not None
    run.ticks.write({"t_s": 0.0, "phase": "TRACK"})
    run.close()
    (run.directory / "blob.bin").write_bytes(b"x" * n_bytes)
    return run.directory


def test_numbered_directories_and_count_bound(tmp_path):
    logs = SortieLogs(tmp_path, keep_sorties=3, max_total_bytes=10**9)
    made = [fill(logs, 100) for _ in range(5)]
    assert [d.name.split("-")[1] for d in made] == ["0001", "0002", "0003", "0004", "0005"]
    gone = logs.prune()
    assert gone == made[:2] and logs.sortie_dirs() == made[2:] and logs.deleted == 2
    nxt = fill(logs, 100)  # numbering goes on after a prune
    assert nxt.name.split("-")[1] == "0006"


def test_size_bound_keeps_the_current_sortie_whole(tmp_path):
    logs = SortieLogs(tmp_path, keep_sorties=100, max_total_bytes=25_000)
    made = [fill(logs, 10_000) for _ in range(4)]
    current = made[-1]
    (current / "blob.bin").write_bytes(b"x" * 30_000)  # a big sortie, alone over the cap
    logs.prune(keep=current)
    assert logs.sortie_dirs() == [current]  # every older one went, the current one is whole
    assert (current / "blob.bin").stat().st_size == 30_000
    assert (current / "ticks.csv").read_text().count("\n") == 2  # header and the row


def test_total_after_prune_within_cap(tmp_path):
    logs = SortieLogs(tmp_path, keep_sorties=100, max_total_bytes=35_000)
    for _ in range(8):
        fill(logs, 10_000)
        logs.prune()
        assert logs.total_bytes() <= 35_000
    assert len(logs.sortie_dirs()) == 3


def test_service_log_rotates_by_size(tmp_path):
    logs = SortieLogs(tmp_path, max_file_bytes=2_000)
    h = logs.service_log_handler(backups=2)
    lg = logging.getLogger("test.service.rotation")
    lg.propagate = False
    lg.addHandler(h)
    lg.setLevel(logging.INFO)
    try:
        for i in range(200):
            lg.info("line %03d %s", i, "y" * 40)
    finally:
        lg.removeHandler(h)
        h.close()
    files = sorted(p.name for p in tmp_path.glob("companion.log*"))
    assert files == ["companion.log", "companion.log.1", "companion.log.2"]
    assert all((tmp_path / f).stat().st_size <= 2_000 for f in files)
    assert "line 199" in (tmp_path / "companion.log").read_text()
