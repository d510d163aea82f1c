"""NSB guidance: task references, the closed-form batched law and the generic pinv oracle."""

from .nsb import GuidanceOutput, ObstacleTasks, nsb_velocity, select_obstacle_tasks
from .tasks import assign_slots, formation_template, quintic_path

__all__ = [
    "GuidanceOutput",
    "ObstacleTasks",
    "assign_slots",
    "formation_template",
    "nsb_velocity",
    "quintic_path",
    "select_obstacle_tasks",
]
