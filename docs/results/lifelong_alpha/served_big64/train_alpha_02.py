from dataclasses import replace
from curricula.train import train_policy
from warehouse.layout import load_layout
from warehouse.qlearning import QLearningConfig
lay = load_layout("warehouse/layouts/big_64.txt")
p, r = train_policy(lay, seed=0, hp=replace(QLearningConfig(), lifelong_alpha=None))
p.save("/tmp/b64/big64_alpha02.npz"); print("trained", r.wall_seconds)
