"""The dataset as users download it: SegFly's published layout (``layout``), the export into it
(``export``) and its statistics (``stats``)."""
