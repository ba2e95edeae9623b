"""Pictures: maps, scenes, cliques and predictions (matplotlib, Agg backend)."""
