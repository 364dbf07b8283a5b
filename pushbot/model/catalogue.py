"""The registered models' and planners' names, without importing torch (for the CLI)."""

from __future__ import annotations

TRAINABLE_SUMMARIES: dict[str, str] = {
    "anp": "the proposed ANP model with action maps and residual attention",
    "hybrid": "the ANP given the physics model's prediction of every push; learns its residual",
    "naive_cnn": "CNN + privileged properties, no priors (MSE)",
    "pushnet": "adapted Push-Net: LSTM over priors + CoM loss (MSE)",
    "feature": "Model I: action and outcome vectors, no mask",
    "no_action_maps": "Model II: tiled mask + action vectors",
    "no_residual_attention": "Model III: MLP decoder instead of residual attention",
}
REFERENCE_NAMES = ("knn", "prior_mean", "physics")
ALL_MODEL_NAMES = (*TRAINABLE_SUMMARIES, *REFERENCE_NAMES)

#: The planners of a trial (pushbot.planning.trial: "lookahead" plans several pushes ahead), and
#: the evaluation's extra variants: the proposed and lookahead planners with their priors
#: updated after every push.
PLANNERS = ("proposed", "baseline", "oracle", "lookahead")
PLANNER_NAMES = (*PLANNERS, "proposed_update", "lookahead_update")
#: What a rig's trial may be asked for: "auto" is lookahead for a pose target or with other
#: objects on the table, else proposed (the paper's, exactly as before pose targets).
TRIAL_PLANNERS = ("auto", "proposed", "baseline", "lookahead")
