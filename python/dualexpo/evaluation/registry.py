"""The evaluation's names: the tables' rows, the depth methods, the engines. A leaf module, so that the
runner, the merge and the report read one list without importing each other."""

__all__ = ["TABLE1", "EXPOSURE_ABLATION", "DR_METHODS", "ENGINES", "METHODS", "SGM_METHODS"]

TABLE1 = ("average", "gradient", "neural", "fixed_dual", "adec")
EXPOSURE_ABLATION = ("adec", "adec_gap_1.5", "adec_reduced_rate", "adec_unequal_start")
DR_METHODS = ("average", "gradient", "neural", "adec")
ENGINES = ("process", "serial", "ray")
# ``EvalConfig.method``: what makes the depth: dual-exposure SGM (the classical engine,
# ``stereo.DualExposureSGM``), SGM with the learned refinement on top (``stereo.refine.RefinedSGM``,
# ``refine_weights``), or the learned network.
METHODS = ("sgm", "refine", "network")
# The methods built on SGM (its settings ``sgm`` apply; the network's switches do not).
SGM_METHODS = ("sgm", "refine")
