"""A method in ten lines: Levenberg-Marquardt on MI, from MIServo's public derivatives.

    MIVS_LAWS=examples/custom_law.py mivs servo --method mi-lm --renderer planar
"""

import numpy as np
from mivs import MIServo, laws


class LevenbergMarquardtMI:
    name = "mi-lm"

    def __init__(self, reference, camera, *, depth=1.0, gain=1.0, mu=0.1):
        self.mi, self.gain, self.mu = MIServo(reference, camera, depth=depth), gain, mu

    def velocity(self, image):  # e = L_MI(I) - L_MI(I*), stepped with H* + mu diag(H*)
        h, e = self.mi.hessian_at_desired, self.mi.gradient(image) - self.mi.gradient_at_desired
        return -self.gain * np.linalg.solve(h + self.mu * np.diag(np.diag(h)), e)

    def cost(self, image):
        return self.mi.mutual_information(image)


laws.register("mi-lm", lambda task, ref, camera: LevenbergMarquardtMI(ref, camera, depth=task.depth, gain=task.gain),
              help="Levenberg-Marquardt on MI (examples/custom_law.py)", cost_label="MI (nats)")
