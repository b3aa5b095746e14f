"""A survey as segfly reads it: the folder with its cameras and poses (``survey``), the frame manifest,
label PNGs and their colour previews, and DJI folders turned into surveys (``dji``)."""
