"""Data-only baselines of a training set (`drape dataset build --out DIR`), no network: the validation
RMS (mm, vector norm) of the offset image at level 0's 64x32 for the skinned template (zero offsets),
the per-garment training mean, ridge regression and kNN-5 from the 16x8 posed-body image, and the
level-0 resolution floor (the target box-downscaled by 4 and brought back). A model that does not
beat these has not learnt the pose dependence the data holds (notes/training.md, session 8).

    python3 scripts/offset_baselines.py DATA_DIR
"""
import json, numpy as np, sys
D = sys.argv[1]
idx = json.load(open(f'{D}/index.json'))
H, W = idx['atlas']; hw = H * W
fb = hw * (6 * 2 + 3 * 4)
masks = []
for g in idx['garments']:
    v = np.fromfile(f"{D}/{g['image']}", dtype='<f4')
    masks.append(v[3 * hw:].reshape(H, W) > 0.5)
def down(x, f):  # [..., H, W] box
    s = x.shape
    return x.reshape(*s[:-2], s[-2] // f, f, s[-1] // f, f).mean(axis=(-3, -1))
def up(x, f):  # nearest up-sampling
    return x.repeat(f, -2).repeat(f, -1)
data = {}  # (garment, split) -> lists
for it in idx['items']:
    raw = np.fromfile(f"{D}/{it['file']}", dtype=np.uint8).reshape(it['frames'], fb)
    half = raw[:, :6 * hw * 2].copy().view('<f2').reshape(-1, 6, H, W)
    body = raw[:, 6 * hw * 2:].copy().view('<f4').reshape(-1, 3, H, W)
    off = half[:, :3].astype(np.float32)
    key = (it['garment'], it['split'])
    d = data.setdefault(key, {'off': [], 'body4': [], 'off4': [], 'motion': []})
    d['off'].append(down(off, 4).astype(np.float32))     # [F,3,64,32] for stats at low res
    d['body4'].append(down(body, 16).astype(np.float32))  # [F,3,16,8]
    d['motion'] += [it['motion']] * it['frames']
    # full-res floor of level 0: box-down 4 then nearest up vs full
    m = masks[it['garment']]
    lo = up(down(off, 4), 4)
    d.setdefault('floor', []).append(((lo - off) ** 2).sum(1)[:, m].mean(1))
    d.setdefault('full', []).append((off ** 2).sum(1)[:, m].mean(1))
for gi, g in enumerate(idx['garments']):
    tr, va = data.get((gi, 'train')), data.get((gi, 'val'))
    if not tr or not va: continue
    m4 = down(masks[gi].astype(np.float32), 4) >= 0.5
    Otr = np.concatenate(tr['off'])[:, :, m4]; Ova = np.concatenate(va['off'])[:, :, m4]  # [F,3,P]
    Btr = np.concatenate(tr['body4']).reshape(len(Otr), -1); Bva = np.concatenate(va['body4']).reshape(len(Ova), -1)
    rms = lambda e: 1000 * np.sqrt((e ** 2).sum(1).mean())
    mean = Otr.mean(0)
    full_tpl = 1000 * np.sqrt(np.concatenate(va['full']).mean()); floor = 1000 * np.sqrt(np.concatenate(va['floor']).mean())
    # ridge from body features (centred) to offsets
    bm, bs = Btr.mean(0), Btr.std(0) + 1e-6
    X = (Btr - bm) / bs; Xv = (Bva - bm) / bs
    Y = (Otr - mean).reshape(len(Otr), -1); 
    res = []
    for lam in [1e0, 1e1, 1e2, 1e3]:
        A = X.T @ X + lam * np.eye(X.shape[1]); Wt = np.linalg.solve(A, X.T @ Y)
        pred = (Xv @ Wt).reshape(Ova.shape) + mean
        res.append((lam, rms(Ova - pred)))
    # kNN (k=5) in body feature space
    d2 = ((Xv[:, None, :] - X[None, ::4, :]) ** 2).sum(-1)
    nn = np.argsort(d2, 1)[:, :5] * 4
    knn = Otr[nn].mean(1)
    print(f"{g['name']:12s} val frames {len(Ova)}: template {rms(Ova):.2f} (full-res {full_tpl:.2f}, L0 floor {floor:.2f}) "
          f"train-mean {rms(Ova - mean):.2f} ridge {' '.join(f'{l:g}:{r:.2f}' for l, r in res)} knn5 {rms(Ova - knn):.2f}  train-set template {rms(Otr):.2f}")
    # per val motion
    mv = np.array(va['motion'])
    for mo in sorted(set(mv)):
        s = mv == mo
        print(f"   {mo:28s} template {rms(Ova[s]):.2f} mean {rms(Ova[s] - mean):.2f} knn {rms(Ova[s] - knn[s]):.2f}")
