"""The evaluation stage: the fixed evaluation and validation state sets (:mod:`.evalset`),
the reference policies that learn nothing (:mod:`.reference`), a run's policy on another
engine (:mod:`.cross_engine`) and on a hardware target (:mod:`.target_eval`). The protocol
interface stays in :mod:`rxr_bench.protocols`, beside the other plugin interfaces."""
