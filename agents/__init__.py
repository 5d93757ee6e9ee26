"""The robots: the Khepera agent and its learning policies."""

from agents.khepera import Khepera, Mode

__all__ = ["Khepera", "Mode"]
