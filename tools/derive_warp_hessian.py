import sympy as sp

x,y,iz = sp.symbols('x y iz')  # iz = 1/Z
d = 1/iz
vx,vy,vz,wx,wy,wz,e = sp.symbols('vx vy vz wx wy wz e')
v = sp.Matrix([vx,vy,vz]); w = sp.Matrix([wx,wy,wz])
def hat(a): return sp.Matrix([[0,-a[2],a[1]],[a[2],0,-a[0]],[-a[1],a[0],0]])
W = hat(w*e)
R = sp.eye(3) + W + W*W/2
V = sp.eye(3) + W/2
t = V*(v*e)
m = sp.Matrix([x,y,1])
q = R*m
lam = (d - t[2])/q[2]
xo = (t[0] + lam*q[0])/d
yo = (t[1] + lam*q[1])/d
dl = [vx,vy,vz,wx,wy,wz]
for name, f in (('gx',xo),('gy',yo)):
    s = sp.series(f, e, 0, 3).removeO()
    c1 = sp.expand(s.coeff(e,1)); c2 = sp.expand(s.coeff(e,2))
    print(name, 'first:', [sp.factor(sp.diff(c1,a)) for a in dl])
    M = sp.Matrix(6,6, lambda i,j: sp.expand(sp.diff(c2, dl[i], dl[j])))
    print(name, 'hessian:')
    for i in range(6):
        for j in range(i,6):
            if M[i,j] != 0: print(f'  M[{i},{j}] =', sp.factor(M[i,j]))
