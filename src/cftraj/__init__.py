"""cftraj: congestion-aware, collision-free multi-agent trajectory prediction.

Everything inside the library is in metres and seconds; loaders convert at the edges.
"""

from __future__ import annotations

__version__ = "0.1.0"
