"""Layer 5b: GNN-SIM, swarm analysis with graph attention (paper Section V).

Reserved for the swarm layer (formation, collective intent, target, time to
target); nothing is implemented here yet and nothing in it is public API. It
will import only ``droneshield.core`` and ``droneshield.tracking`` and keep
torch and torch_geometric optional (the ``[ml]`` extra).
"""
