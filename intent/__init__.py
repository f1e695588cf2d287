"""Layer 5a: BICE, behavioural intent classification (paper Section IV).

Reserved for the intent layer (six intent classes, 30/60/120 s forecasts);
nothing is implemented here yet and nothing in it is public API. It will
import only ``droneshield.core`` and ``droneshield.tracking`` and keep torch
optional (the ``[ml]`` extra).
"""
