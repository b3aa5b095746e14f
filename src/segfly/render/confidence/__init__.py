"""How sure each rendered label is: the per-pixel evidence a traced render leaves (``evidence``), the
strata of that evidence (``strata``), the calibrated model that turns it into a confidence map (``model``),
and the self-check that estimates a scene's accuracy from it without truth (``selfcheck``)."""
