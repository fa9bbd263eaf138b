"""Does the Levenberg-Marquardt polish help? L-BFGS alone against L-BFGS + LM on the shipped data."""
import numpy as np
from jaxpen._data import load_csv
from jaxpen import _fit
pb=_fit.prepare(load_csv("data/spinning_sphere_reconstructed.csv"))
th0, free = _fit._theta_start(pb, None, {"Kv[dem]":0.68})
ev=_fit._Evaluator(pb, np.ones(pb.ds.n), free)
th, n = _fit._lbfgs(ev, th0)
print("lbfgs its", n, "loss", ev.loss(th), "|grad|", np.linalg.norm(ev.grad(th)), _fit.natural_values(pb, th))
th2, n2, ok = _fit._levenberg_marquardt(ev, th)
print("LM its", n2, "loss", ev.loss(th2), "|grad|", np.linalg.norm(ev.grad(th2)), _fit.natural_values(pb, th2))
print("rel change", np.abs(_fit.natural_values(pb, th2)/_fit.natural_values(pb, th)-1))
# L-BFGS run longer with tighter ftol
ev2=_fit._Evaluator(pb, np.ones(pb.ds.n), free)
th3, n3 = _fit._lbfgs(ev2, th0, ftol=0.0, max_iter=200)
print("lbfgs ftol=0", n3, ev2.calls, "loss", ev2.loss(th3), "|grad|", np.linalg.norm(ev2.grad(th3)))
