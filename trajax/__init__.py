"""trajax: batched, compiled optimal trajectories for 6-DOF arms from octic time profiles."""
import jax

jax.config.update("jax_enable_x64", True)
