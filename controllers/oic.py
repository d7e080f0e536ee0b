"""Object Impedance Control (OIC, Schneider and Cannon), as the paper describes it (Sect. 2, Appendix B (B.6)-(B.7)).

The impedance is imposed at the object level only, by feedforward: the commanded object acceleration (A.2)

.. math:: \\ddot x_{cmd} = \\ddot x_{des} + M_{des}^{-1}(k_d \\dot e + k_p e + \\hat F_c)

gives the required EE wrenches F_e = G#(M x_dd_cmd + F_omega - F_o - F_c_hat) (+ internal forces), and each arm
realises, by its own computed torque, the EE acceleration that keeps the grasp under that object acceleration
(the rigid-body image of x_dd_cmd at its grasp, from the *measured* object state) plus its share of the wrench:

.. math::
    a_i = a_{cmd} + \\alpha_{cmd} \\times r_i + \\omega \\times (\\omega \\times r_i), \\qquad
    \\tau_i = J_i^T(\\Lambda_i a_i + \\tilde C_i + F_{e}^{(i)}) + N_i \\tau_0 .

There is no EE position or velocity feedback (the (B.7a) structure: every member is accelerated at x_dd_cmd).
The paper pairs OIC with the desired- or commanded-acceleration estimators (A.2); the default here is the
commanded one, low-passed (:data:`mic_pin.core.estimation.DEFAULT_FILTER_TIME_CONSTANT`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from controllers.base import ImpedanceGains, PostureTask, task_torque
from controllers.object_level import ObjectLevelController
from mic_pin.core.arm import Arm
from mic_pin.core.control import ControlOutput, Measurement
from mic_pin.core.estimation import ContactForceEstimator, make_estimator
from mic_pin.core.grasp import Grasp
from mic_pin.core.measurement_check import CheckedMeasurement
from mic_pin.core.payload import Payload
from mic_pin.core.trajectory import Trajectory

__all__ = ["OIC"]


class OIC(ObjectLevelController):
    """Object Impedance Control: object-level impedance by feedforward, no EE feedback.

    Arguments as :class:`controllers.object_level.ObjectLevelController`; ``estimator`` defaults to
    ``"commanded"``, low-passed (:func:`mic_pin.core.estimation.make_estimator`).

    Diagnostics: ``e``, ``e_dot``, ``xdd_cmd``, ``F_c_hat``, ``ee_acc_cmd{i}``, and (``diagnostics=True``)
    ``F_e_req``, ``internal_force``.
    """

    name = "oic"

    def __init__(
        self,
        arms: Sequence[Arm],
        payload: Payload,
        grasps: Sequence[Grasp],
        trajectory: Trajectory,
        gains: ImpedanceGains,
        *,
        estimator: str | ContactForceEstimator | None = None,
        posture: PostureTask | Sequence[PostureTask | None] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            arms,
            payload,
            grasps,
            trajectory,
            gains,
            estimator=make_estimator(estimator, default="commanded"),
            posture=posture,
            **kwargs,
        )

    def tick(self, cm: CheckedMeasurement, measurement: Measurement) -> ControlOutput:
        """This tick's torques (called by :meth:`compute`, which checks the measurement and makes it a transaction)."""
        tk = self.object_level(cm, measurement)
        obj = self.object_model
        acc_obj = obj.acceleration_to_twist_dot(tk.xdd_cmd)  # (a_G, alpha), world
        w = obj.twist[3:]
        Kw = pin.skew(w)
        n = self.n
        ACC = np.empty((n, 6))
        r = tk.r_ee  # keep the grasp where each EE is
        ACC[:, :3] = acc_obj[:3] + r.dot((pin.skew(acc_obj[3:]) + Kw.dot(Kw)).T)  # a + alpha x r + w x (w x r)
        ACC[:, 3:] = acc_obj[3:]
        taus = []
        diag: dict[str, np.ndarray] = {"e": tk.err.e, "e_dot": tk.err.e_dot, "xdd_cmd": tk.xdd_cmd, "F_c_hat": tk.Fc}
        for i, s in enumerate(self.slots):
            acc = ACC[i] if s.full else ACC[i][s.rows6]
            qf = tk.Q_f[i] if s.full else tk.Q_f[i][s.rows6]
            tau = task_torque(s, acc, qf)  # J^T (Lambda acc + C_tilde + Q_f) + N (C + tau_0)
            taus.append(tau)
            diag[f"ee_acc_cmd{i}"] = acc
        self.diagnose_grasps(tk, diag)
        return self.finite_output(cm, tk.ref, taus, diag)
