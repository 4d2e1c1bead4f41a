"""How well the noise level of a channel is read from its differences, by order.

Seeded truth runs (``workbench.studies.truth.truth_pair``: hanging, free swing and
balancing, 20 s at 100, 200, 1000 and 5000 Hz, two seeds each, sensors drawn per run)
give each channel's true error (measured minus the noise-free run). For each, the
estimate from differences of order 3, 4, 5 and 6 alone, the least of them
(:func:`workbench.ident.data.noise.noise_level` without the inputs) and the least of them
with the input's part taken out (``noise_level(y, u)``;
:meth:`~workbench.ident.data.measurements.Measurement.noise_std` takes it out of the
outputs in :data:`~workbench.ident.data.measurements.INPUT_DRIVEN` only) are printed as
ratios to the truth, with the shares within 10 % (the last: as ``noise_std`` reads them).

Run: ``python analyses/noise_orders.py`` (seeds 700000 + seed + rate).
"""
import numpy as np
from math import comb
from scipy import stats
from workbench.studies.truth import truth_pair
from workbench.ident.data.measurements import INPUT_DRIVEN
from workbench.ident.data.noise import noise_level, resolution

def est(y, k, res):
    d = np.diff(y, k); c = np.sqrt(comb(2*k, k))
    if res.step > 0:
        s = np.sqrt(np.pi/2)*np.mean(np.abs(d-np.median(d)))/c
    else:
        s = stats.median_abs_deviation(d, scale="normal")/c
    return max(float(s), res.floor)

rows=[]
for kind in ["hanging","freeswing","upright_none"]:
    for rate in [100.0, 200.0, 1000.0, 5000.0]:
        for seed in [1,2]:
            try:
                m, c, *_ = truth_pair(kind, 700000+seed+int(rate), rates=(rate,), min_s=20, max_s=20, max_samples=100000)
            except Exception as e:
                print(kind, rate, seed, "ERR", str(e)[:60]); continue
            for i, nm in enumerate(m.output_names):
                if nm=="x" and kind=="freeswing": continue
                y=m.outputs[:,i]; tru=float(np.std(y-c.outputs[:,i]))
                res=resolution(y)
                e={k: est(y,k,res)/tru for k in (3,4,5,6)}
                cur=e[3]
                mn=noise_level(y)/tru
                wu=noise_level(y, m.inputs)/tru
                rows.append((kind,rate,nm,cur,mn,e,wu))
                print(kind, int(rate), seed, nm, "order 3 %.3f"%cur, "least %.3f"%mn,
                      "with u %.3f"%wu, " ".join("%d:%.3f"%(k,v) for k,v in e.items()), "q" if res.step>0 else "-", flush=True)
cur=np.array([r[3] for r in rows]); mn=np.array([r[4] for r in rows]); wu=np.array([r[6] for r in rows])
ns=np.array([r[6] if r[2] in INPUT_DRIVEN else r[4] for r in rows])
print("within 10 %% of the truth: third differences %.3f, the least of orders 3-6 %.3f, with the input's part taken out %.3f, as noise_std reads them %.3f, of %d channels" % (np.mean(np.abs(cur-1)<0.1), np.mean(np.abs(mn-1)<0.1), np.mean(np.abs(wu-1)<0.1), np.mean(np.abs(ns-1)<0.1), len(rows)))
for nm in ("alpha", "x"):
    for rate in (100.0, 200.0):
        sel=[i for i, r in enumerate(rows) if r[2]==nm and r[1]==rate]
        if sel:
            print("%s at %g Hz: least %.2f-%.2f, with u %.2f-%.2f" % (nm, rate, mn[sel].min(), mn[sel].max(), wu[sel].min(), wu[sel].max()))
