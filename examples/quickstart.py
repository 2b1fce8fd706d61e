"""Train every verb on the embedded demonstrator and generate place-on for a new scene.

Run: python examples/quickstart.py
"""

import rpdhmm
from rpdhmm.experiments.demonstrator import make_experiment

# The paper's data sets, simulated: TA-9 has nine demonstrations per verb.
experiment = make_experiment(seed=0)
models, reports = rpdhmm.learn(experiment.training(9))
model = rpdhmm.Model(models)
for verb, report in reports.items():
    print(f"{verb:12s} frame {report.chosen_type}, {report.n_states} states")

# A scene the learner has never seen: put the cup on the box.
scene = rpdhmm.Scene({"cup": [250.0, 60.0], "box": [110.0, 75.0], "ball": [180.0, 150.0]})
out = model.generate(scene, "place-on", trajector="cup", reference="box", samples=5, seed=1)
print("place-on:", len(out.trajectory), "frames from", out.trajectory[0].round(1),
      "to", out.trajectory[-1].round(1), "(box at [110, 75])")

# Which verb and landmark explain a trajectory?
best = model.recognize(scene, out.trajectory, trajector="cup")[0]
print(f"recognised as {best.verb!r} with reference {best.reference!r}")

# The same under conditions: through a point at frame 30, and 15 px clear of the ball.
out = model.generate(scene, "place-on", trajector="cup", reference="box",
                     via=[rpdhmm.ViaPoint(30, [200.0, 120.0])], clearance={"ball": 15.0})
clear = min(float(((p - scene.objects["ball"]) ** 2).sum() ** 0.5) for p in out.trajectory)
print(f"via frame 30 at {out.trajectory[30].round(1)}, {clear:.1f} px from the ball")
