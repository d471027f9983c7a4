"""Evaluation: metrics, running episodes, loading policies (trained, or the guides of evac2d.guides), strandings."""
