"""What one scene builds, from the modalities it was flown with (workflow/rules/common.smk asks it per scene).

A scene's semantic cloud lives in one reconstruction, its *base*: the RGB one where the scene has RGB frames
(the paper's), else the thermal one (a thermal-only flight). Its labels come from lifting manual labels of RGB
frames, or from a classified cloud of the site (``semantic.source: cloud``, or the only source a scene without
RGB frames can have); a scene with neither stops after its reconstruction, saying what it needs. Its thermal
frames are registered to the RGB cloud where it has both and both are reconstructed.
"""

from __future__ import annotations

from dataclasses import dataclass

from segfly.synth.config import SynthConfig

MODALITIES = ("rgb", "thermal")


@dataclass(frozen=True)
class ScenePlan:
    modalities: tuple[str, ...]  # flown, in MODALITIES order
    base: str | None  # the reconstruction holding the semantic cloud; None: nothing to reconstruct
    labels: str | None  # lifting | cloud; None: no label source
    registered: bool  # thermal frames registered to the RGB cloud (RGB_aligned)
    reconstructed: tuple[str, ...]  # the modalities whose SfM and MVS run, base first

    def needs(self, scene: str) -> str:
        """What a scene without a label source needs, as the sentence its stop says."""
        flown = " and ".join(self.modalities) or "no"
        return (
            f"scene {scene} has {flown} frames and no label source: manual labels are lifted from RGB frames, "
            f"so give it a classified cloud of the site (semantic.clouds.{scene}.path: a LAS/LAZ or PLY with "
            "classes), or fly the site with an RGB camera too; its reconstruction is built and gated meanwhile"
        )


def plan_scene(
    modalities,
    recon_modalities,
    registration: bool = True,
    classified: bool = False,
    cloud_labelled: bool = False,
    geometry: str = "reconstruction",
) -> ScenePlan:
    """The plan of a scene flown with ``modalities``: ``recon_modalities`` (reconstruction.modalities) and
    ``registration`` (registration.enabled) as configured; ``classified``: the scene has a classified cloud,
    ``cloud_labelled``: it is its semantic cloud (semantic.source: cloud); ``geometry`` (geometry.source):
    reconstruction, or an oracle or imported RGB geometry that no SfM makes."""
    flown = tuple(m for m in MODALITIES if m in set(modalities))
    if "rgb" in flown:
        base = "rgb"
    elif "thermal" in flown and "thermal" in recon_modalities and geometry == "reconstruction":
        base = "thermal"
    else:
        base = None
    if classified and (cloud_labelled or base != "rgb"):
        labels = "cloud"
    else:
        labels = "lifting" if "rgb" in flown else None
    registered = registration and "thermal" in recon_modalities and set(MODALITIES) <= set(flown)
    if geometry == "reconstruction":  # the base, and what else reconstruction.modalities asks
        reconstructed = [base] if base else []
        reconstructed += [m for m in flown if m in recon_modalities and m not in reconstructed]
    else:  # an oracle or imported RGB geometry: only the thermal frames registered to it
        reconstructed = ["thermal"] if registered else []
    return ScenePlan(flown, base, labels, registered, tuple(reconstructed))


def synthetic_layout(settings: dict) -> tuple[list[str], list[int]]:
    """(modalities, altitudes) of a synthetic scene from its generator settings: the generator flies exactly
    those, so a dry run plans the scene whole."""
    modalities = list(MODALITIES) if settings["thermal"] else ["rgb"]
    return modalities, [int(a) for a in settings.get("altitudes_m", SynthConfig().altitudes_m)]


def manifest_layout(frames) -> tuple[list[str], list[int]]:
    """(modalities, altitudes) of a real scene from its manifest's ``modality`` and ``altitude_m`` columns: a
    survey flown at one altitude or at 35/60/80 m plans just those."""
    modalities = sorted(set(frames.modality), key=MODALITIES.index)
    return modalities, sorted({int(a) for a in frames.altitude_m})
