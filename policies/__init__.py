"""The learning side on Stable-Baselines3: MAPPO (a MaskablePPO subclass), critics, masked heads.

Filled by the MAPPO issue; the package exists so the layout installs as the user asked.
"""
