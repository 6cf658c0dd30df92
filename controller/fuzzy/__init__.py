"""Mamdani fuzzy systems: the model, its validation and the JSON format (system.py), MATLAB
.fis files (fis.py), both by suffix (files.py), and the compiled evaluator (compiled.py,
_kernel.c over the C core controller/native/fuzzy_eval.c). The tests hold the evaluator to
skfuzzy (tests/fuzzy_reference.py) and to the definition in numpy (definition.py, imported by
the tests only, not shipped in the FMUs).
"""
from .compiled import CompiledEvaluator
from .files import load_system, save_system
from .system import (FORMAT, METHODS, MF_PARAMETERS, FuzzyFileError, FuzzySystem,
                     MembershipFunction, Rule, Variable, crisp_inputs, system_from_dict,
                     system_to_dict, validate, validate_variable)

__all__ = ["CompiledEvaluator", "load_system", "save_system", "FORMAT", "METHODS",
           "MF_PARAMETERS", "FuzzyFileError", "FuzzySystem", "MembershipFunction", "Rule",
           "Variable", "crisp_inputs", "system_from_dict", "system_to_dict", "validate",
           "validate_variable"]
