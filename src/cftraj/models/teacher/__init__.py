"""The CF-LSTM teacher (registered as ``teacher``): congestion graphs, GCN-VAE, Q(o).

See ``docs/teacher.md``.  The student uses :meth:`Teacher.mixture` (a :class:`Mixture`
per row) and :meth:`Teacher.latent`.
"""

from cftraj.models.teacher.graphs import FocalGraphs, focal_graphs, nearest_rows, node_features
from cftraj.models.teacher.mixture import (
    DeepMixtureHead,
    Mixture,
    OnlineGMM,
    fit_global_gmm,
    responsibilities,
)
from cftraj.models.teacher.model import MixtureKind, Teacher, TeacherConfig, TeacherEncoding
from cftraj.models.teacher.vae import EdgeDecoder, GCNEncoder, edge_targets

__all__ = [
    "DeepMixtureHead",
    "EdgeDecoder",
    "FocalGraphs",
    "GCNEncoder",
    "Mixture",
    "MixtureKind",
    "OnlineGMM",
    "Teacher",
    "TeacherConfig",
    "TeacherEncoding",
    "edge_targets",
    "fit_global_gmm",
    "focal_graphs",
    "nearest_rows",
    "node_features",
    "responsibilities",
]
