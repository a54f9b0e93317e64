"""Derives the second-order image motion of a fronto-parallel plane under expm (SymPy).

    python tools/derive_warp_hessian.py

Prints the first and second derivatives with respect to the twist of the inverse
image motion g(v, x): the pixel (x, y) of the image taken after the motion expm(v)
maps to the pixel g of the current image that saw the same point of the plane at
depth Z. The second derivatives are the entries of add_warp_hessian in
cpp/include/mivs/interaction.hpp (tested there against finite differences).
"""

import sympy as sp

x, y, iz = sp.symbols("x y iz")  # iz = 1/Z
vx, vy, vz, wx, wy, wz, e = sp.symbols("vx vy vz wx wy wz e")
TWIST = [vx, vy, vz, wx, wy, wz]


def hat(a):
    return sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def inverse_motion():
    """(x_old, y_old) to second order in e, for the twist e v (expm to second order)."""
    v, w = sp.Matrix([vx, vy, vz]), sp.Matrix([wx, wy, wz])
    big_w = hat(w * e)
    r = sp.eye(3) + big_w + big_w * big_w / 2
    t = (sp.eye(3) + big_w / 2) * (v * e)
    d = 1 / iz
    q = r * sp.Matrix([x, y, 1])
    lam = (d - t[2]) / q[2]  # where the ray of (x, y) meets the plane z = d
    return (t[0] + lam * q[0]) / d, (t[1] + lam * q[1]) / d


def main():
    for name, f in zip(("gx", "gy"), inverse_motion(), strict=True):
        s = sp.series(f, e, 0, 3).removeO()
        first, second = sp.expand(s.coeff(e, 1)), sp.expand(s.coeff(e, 2))
        print(name, "first:", [sp.factor(sp.diff(first, a)) for a in TWIST])
        hessian = sp.Matrix(6, 6, lambda i, j, c=second: sp.expand(sp.diff(c, TWIST[i], TWIST[j])))
        print(name, "hessian:")
        for i in range(6):
            for j in range(i, 6):
                if hessian[i, j] != 0:
                    print(f"  H[{i},{j}] =", sp.factor(hessian[i, j]))


if __name__ == "__main__":
    main()
