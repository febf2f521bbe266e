"""Owns the paper's experiments, learning runs on a robot, baselines, peers and volunteers.
May import teleop, learning, robot, inputs, storage (docs/architecture.md, Package map).

- `learning_session`: a MultiDonut learning run on a robot, written trial by trial to a session
  (resumable after a crash); `baselines`/`ablations`: repeat-a-success, uniform random search and
  the Gaussian without holes, run through the same loop.
- `volunteers`/`demo_data`: simulated novices playing through the real teleop path.
- `experiment_*`: unreliability (Fig 3), init (Fig 8), humans (Fig 9), adaptation (Fig 10),
  each a generator of progress that writes raw runs, a summary and the paper's claims checked.
- `session_stats`: Table I statistics and how well a Fitness Gaussian separates hits and misses.

See docs/experiments.md. Nothing here imports Qt; figures are drawn by `robota_gui.gui.figures`.
"""
