"""Scene model: agents as arrays with validity masks, coordinate frames and the on-disk cache."""

from simmf.scene.frames import agent_to_world, world_to_agent, wrap_angle
from simmf.scene.scene import STATE_FIELDS, Scene, SceneValidationError
from simmf.scene.types import AgentType, map_agent_type

__all__ = [
    "STATE_FIELDS",
    "AgentType",
    "Scene",
    "SceneValidationError",
    "agent_to_world",
    "map_agent_type",
    "world_to_agent",
    "wrap_angle",
]
