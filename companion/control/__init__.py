"""The control laws of the landing, as pure batch-capable functions and one controller class.

* :mod:`~companion.control.reference`: the eq. 33 sigmoid and a smooth climb, with derivatives;
* :mod:`~companion.control.altitude`: ``u = K e + d2H/dt2`` and ``T = m (u + g) / (cos phi cos theta)``;
* :mod:`~companion.control.lateral`: backstepping on the jerk dynamics (Remark 1);
* :mod:`~companion.control.thrust`: newtons to SET_ATTITUDE_TARGET.thrust for PX4 / ArduPilot;
* :mod:`~companion.control.monitor`: ``V = e^T P^-1 e`` and the attraction time (eq. 28);
* :mod:`~companion.control.law`: :class:`~companion.control.law.LandingController`, the
  ``update(t, measurement, reference) -> command`` contract the daemon and the campaign share.
"""
