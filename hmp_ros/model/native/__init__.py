"""Optional native (C) kernels, built at first use; see :mod:`.build`."""
