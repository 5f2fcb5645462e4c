"""Maintainer commands that are not ``copskin`` verbs, one module each, run as
``python -m copskin.cli.tools.<name>``:

- :mod:`.ship` — ship a trained run into ``policies/<task>/<obs>/`` (:func:`copskin.rl.ship.ship`);
- :mod:`.grasps` — search the insertion grasps and store them in
  ``copskin/tasks/data/insertion_grasps.yaml`` (:func:`copskin.tasks.grasp.find_grasp`);
- :mod:`.balance_controller` — the privileged scripted balance controller
  (:class:`copskin.tasks.balance_control.BallController`) scored on the evaluation protocol.

They live in the command layer, like the verbs, so that the library packages they drive import
no argparse.
"""
