# Input functions and settings of the rules in evaluate.smk (included there).
def oracle_comparison(wildcards):
    """With geometry.compare_oracle, the oracle geometry a synthetic scene is also scored with."""
    if GEOMETRY == "oracle" or not config["geometry"]["compare_oracle"] or wildcards.scene not in SYNTHETIC.index:
        return {}
    s = wildcards.scene
    return {"oracle_points": f"results/{s}/oracle/points.ply", "oracle_poses": f"results/{s}/oracle/poses.parquet"}


def reconstruction_tables():
    """The tables evaluation_summary gathers: synthetic scenes' evaluation, real scenes' reference comparison."""
    tables = [t for t in reconstruction_targets() if Path(t).name in ("evaluation.md", "reference.md")]
    return [t.replace(".md", ".parquet") for t in tables]


def registered_thermal(wildcards):
    """A registered scene's thermal poses and cameras: the trade-off renders thermal frames as render_labels does."""
    if not registers(wildcards.scene):
        return {}
    folder = f"results/{wildcards.scene}/registration"
    return {"thermal_poses": f"{folder}/poses.parquet", "thermal_cameras": f"{folder}/cameras.yaml"}


def rendered_root(wildcards):
    """The folder holding a scene's rendered labels, one {modality}/{alt}m folder each (rendered_targets)."""
    return f"results/{wildcards.scene}/labels"
