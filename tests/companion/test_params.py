"""Parameter files: loaded, validated, one-line errors naming file, key and expected unit."""

import subprocess
import sys
from dataclasses import FrozenInstanceError
from pathlib import Path

import pytest

from companion.constants import GRAVITY_M_S2
from companion.errors import ConfigError
from companion.params import DATA_DIR, load_vehicle

GOOD = (DATA_DIR / "vehicle_table1.yaml").read_text()


def test_table_one_vehicle_loads():
    v = load_vehicle()
    assert v.mass_kg == 1.25 and v.arm_length_m == 0.5
    assert v.inertia_kg_m2 == (8.1e-3, 8.1e-3, 14.2e-3)
    assert v.lift_factor_n_s2 == pytest.approx(54.2e-6)
    # science.md: hover rotor speed 238 rad/s, 3.07 N a rotor
    assert v.hover_rotor_speed_rad_s == pytest.approx(238, abs=0.5)
    assert v.weight_n / 4 == pytest.approx(3.07, abs=0.01)
    assert v.max_thrust_n == pytest.approx(2.0 * 1.25 * GRAVITY_M_S2)
    with pytest.raises(FrozenInstanceError):
        v.mass_kg = 2.0  # type: ignore[misc]


@pytest.mark.parametrize(
    "text, expect",
    [
        (GOOD.replace("mass_kg: 1.25", "mass_kg: -1"), ["key mass_kg", "> 0", "(kg)", "-1"]),
        (GOOD.replace("mass_kg: 1.25", "mass_kg: heavy"), ["key mass_kg", "(kg)", "heavy"]),
        ("\n".join(line for line in GOOD.splitlines() if not line.startswith("k_w_n_s_m")),
         ["key k_w_n_s_m is missing", "(N s/m)"]),
        (GOOD + "\nmotor_count: 4\n", ["unknown key 'motor_count'"]),
        (GOOD.replace("inertia_kg_m2: [8.1e-3, 8.1e-3, 14.2e-3]", "inertia_kg_m2: [1, 2]"),
         ["key inertia_kg_m2", "list of 3", "(kg m^2)"]),
        (GOOD.replace("rotor_configuration: x", "rotor_configuration: hexa"),
         ["key rotor_configuration", "'x', 'plus'"]),
        (GOOD.replace("mass_kg: 1.25", "mass_kg: [1.25"), ["malformed YAML", "line"]),
        ("- just\n- a list\n", ["expected a mapping"]),
        (GOOD.replace("rotor_speed_min_rad_s: 60.0", "rotor_speed_min_rad_s: 300.0"),
         ["rotor_speed_min_rad_s", "hover rotor speed"]),
        (GOOD.replace("mass_kg: 1.25", "mass_kg: .nan"), ["key mass_kg", "not finite"]),
    ],
)
def test_bad_vehicle_file_one_line_error(tmp_path: Path, text, expect):
    path = tmp_path / "vehicle.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_vehicle(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert str(path) in msg
    for part in expect:
        assert part in msg


def test_missing_file(tmp_path: Path):
    with pytest.raises(ConfigError, match="file not found"):
        load_vehicle(tmp_path / "nope.yaml")


def test_cli_bad_vehicle_file_exit_2_no_traceback(tmp_path: Path):
    path = tmp_path / "vehicle.yaml"
    path.write_text(GOOD.replace("mass_kg: 1.25", "mass_kg: -3"))
    proc = subprocess.run(
        [sys.executable, "-m", "companion.check_params", "--vehicle", str(path)],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "mass_kg" in lines[0] and "(kg)" in lines[0]
