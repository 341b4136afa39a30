import numpy as np
from lfjc.core.config import load_config
from lfjc.derive import build_controller
from lfjc.sim.simulate import ClosedLoop
from lfjc.sim.twin import TwinLoop, apply_twin_overlay, default_twin_overlay
cfg = load_config()
rig = apply_twin_overlay(cfg, default_twin_overlay())
out = {}
D = 1.5
for name in ("lqr", "gdi", "agdi"):
    law = build_controller(name, cfg)
    for sensor in ("ideal", "rig"):
        r = ClosedLoop(cfg, law, sensor).run("square", D)
        out[f"sim_{sensor}_{name}"] = np.column_stack([r.x, r.u])
    for tag, c in (("twinrig", rig),
                   ("twindelay", cfg.replace("twin", computation_delay=True)),
                   ("twinnoise", cfg.replace("twin", noise_std=2e-5, quantization=True, mismatch_K_s=0.9))):
        r = TwinLoop(c, law).run("square", D)
        out[f"{tag}_{name}"] = np.column_stack([r.x, r.u])
np.savez_compressed("tests/data/loop_golden.npz", **out)
print({k: v.shape for k, v in out.items()})
