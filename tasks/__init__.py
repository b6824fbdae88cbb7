"""morphbench.tasks: task specifications and gymnasium environments on the simulator.

Importing this package registers the six robot tasks in gymnasium, so that::

    import gymnasium
    import morphbench.tasks

    env = gymnasium.make("morphbench/Walker-v0", body=design)

works (``gymnasium.make("morphbench.tasks:morphbench/Walker-v0", body=design)`` imports the
package itself). The same tasks are in the benchmark's task registry through the
``morphbench.tasks`` entry-point group (:mod:`morphbench.tasks.robot_tasks`).

Modules: :mod:`~morphbench.tasks.spec` (what a task is), :mod:`~morphbench.tasks.worlds` (worlds
as JSON data), :mod:`~morphbench.tasks.base` (the shared environment machinery),
:mod:`~morphbench.tasks.locomotion` and :mod:`~morphbench.tasks.manipulation` (the six
environments), :mod:`~morphbench.tasks.observations` (observation components and their
assembly), :mod:`~morphbench.tasks.features` (UpStepper's terrain sensor),
:mod:`~morphbench.tasks.render` (frames, PNG and GIF), :mod:`~morphbench.tasks.examples`
(hand-made designs and gaits that solve each task). ``bench show`` is :mod:`morphbench.show`.
"""

from morphbench.tasks.robot_tasks import (
    CARRIER,
    CATCHER,
    CLIMBER,
    PUSHER,
    ROBOT_TASKS,
    UPSTEPPER,
    WALKER,
    RobotTask,
    register_gymnasium,
)

register_gymnasium()

__all__ = ["CARRIER", "CATCHER", "CLIMBER", "PUSHER", "ROBOT_TASKS", "UPSTEPPER", "WALKER", "RobotTask", "register_gymnasium"]
