"""simmf: Semantics-aware Interactive Multiagent Motion Forecasting.

Data flows one way through the sub-packages, each importing only the ones before it:

``scene`` (agents, frames, cache) -> ``maps`` (vector maps, spatial indices) -> ``sources``
(dataset adapters and the synthetic world) -> ``cliques`` (semantic clique formation) -> ``viz``
-> ``cli``.
"""

from simmf.scene.types import AgentType

__all__ = ["AgentType", "__version__"]
__version__ = "0.1.0"
