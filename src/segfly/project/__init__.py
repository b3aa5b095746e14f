"""A project folder as the workflow sees it: the scene sheet and the start-up check (``scenes``), what each
scene needs (``plan``), which folders are the user's (``ownership``), damaged outputs (``integrity``) and the
configuration reference (``config_reference``)."""
