# Input functions and settings of the rules in selfcheck.smk (included there).
def rendered_rgb(wildcards):
    """A scene's rendered RGB label folders, one per altitude (the self-check's coverage is theirs)."""
    _, altitudes = scene_layout(wildcards.scene)
    return expand("results/{scene}/labels/rgb/{alt}m", scene=wildcards.scene, alt=altitudes)


SELFCHECK = config["selfcheck"]


SELFCHECK_SCENES = [s for s in SCENES.index if s not in CLOUD_LABELLED] if SELFCHECK["enabled"] else []


def selfchecked():
    """The scenes whose self-check runs: those whose cloud is lifted (a real scene's plan is known once its
    manifest is: only inside an input function)."""
    return [s for s in SELFCHECK_SCENES if scene_plan(s).labels == "lifting"]


def selfcheck_targets():
    """Synthetic scenes' self-checks and the summary, which gathers the real scenes' (selfchecked)."""
    if not SELFCHECK_SCENES:
        return []
    synthetic = [s for s in SELFCHECK_SCENES if s in SYNTHETIC.index]
    return expand("results/{scene}/selfcheck/selfcheck.parquet", scene=synthetic) + [
        "results/evaluation/selfcheck.parquet"
    ]
