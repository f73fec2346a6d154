"""Results I/O: the H5MD 1.1 writer and checker, the reader beside it (both take their paths
from :mod:`cem_core.io.paths`), and the XDMF sidecar for ParaView."""

from cem_core.io.h5md import FINAL_STATUSES, STATUSES, H5MDWriter
from cem_core.io.h5md_check import check_h5md
from cem_core.io.results import Results
from cem_core.io.xdmf import write_xdmf

__all__ = ["FINAL_STATUSES", "STATUSES", "H5MDWriter", "Results", "check_h5md", "write_xdmf"]
