"""Test configuration: float64 everywhere (the project's default precision)."""
import jax

jax.config.update("jax_enable_x64", True)
