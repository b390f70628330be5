"""Model B (spec 03): a tire rolling on a viscoelastic soil layer.

The layer's moving-load kernels (``_layer``), the multi-spring tire (``_springtire``), the
contact solve (``_contact``), cone index and CBR (``_strength``) and the force tables a ground
roll interpolates (``_soiltable``). Depends only on ``_core``. The public names are re-exported
from ``tiresoil_jax``.
"""
