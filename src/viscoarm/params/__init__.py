"""Parameters: frozen dataclasses in SI units, shipped presets, validated TOML loading."""
from .loader import (MAX_MODES, PRESETS, list_presets, load_identified, load_params,
                     load_params_text, params_from_dict)
from .model import INTEGRATORS, ArmParams, EquipmentParams, Params, assumptions, per_joint

__all__ = ["INTEGRATORS", "ArmParams", "EquipmentParams", "Params", "assumptions", "per_joint",
           "load_params", "list_presets", "params_from_dict", "PRESETS", "MAX_MODES",
           "load_params_text", "load_identified"]
