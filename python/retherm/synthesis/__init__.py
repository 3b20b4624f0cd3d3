"""Robust fixed-structure H-infinity PID synthesis for the retinal thermal plant.

Modules, one concept each:

* :mod:`.uncertainty` - the sampled first-order plant and the (tau, kappa) band;
* :mod:`.pid` - the discrete PID in the engine's form;
* :mod:`.weights` - the weights and the generalized plant of the paper's Fig. 7;
* :mod:`.hinfnorm` - SLICOT ab13dd (exact reference) and the batched peak search;
* :mod:`.family` - a PID's loops over many scenario plants, norms and gradients;
* :mod:`.optimize` - SLSQP on the epigraph of the maximum of peak gains;
* :mod:`.robust` - the systune-like robust loop (tune, find the worst plant, add it);
* :mod:`.verify` - robust stability (critical gains), margins, engine shots;
* :mod:`.timedesign` - the time-domain objective and its trade-off front;
* :mod:`.configio` - writing the engine config; :mod:`.plots`; :mod:`.report`;
  :mod:`.cli` - ``tools/synth.py``.
"""

from .errors import SynthesisError, UncertaintySetError, UnstableLoopError
from .family import LoopFamily
from .hinfnorm import hinfnorm_slicot, peak_gains, ss_peak_gains
from .pid import PAPER_PID, Pid
from .robust import robust_synthesis, worst_case
from .uncertainty import TS_S, UncertaintySet, plant_coefficients, plant_tf
from .weights import Weights, closed_loop, generalized_plant

__all__ = [
    "SynthesisError",
    "UncertaintySetError",
    "UnstableLoopError",
    "LoopFamily",
    "hinfnorm_slicot",
    "peak_gains",
    "ss_peak_gains",
    "PAPER_PID",
    "Pid",
    "robust_synthesis",
    "worst_case",
    "TS_S",
    "UncertaintySet",
    "plant_coefficients",
    "plant_tf",
    "Weights",
    "closed_loop",
    "generalized_plant",
]
