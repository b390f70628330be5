"""Reproductions of the papers' tables and figures: the Lockheed C-130 report (``_lockheed``) and
Pi's viscoelastic-contact paper (``_pi``). Used by ``tiresoil reproduce``.
"""
