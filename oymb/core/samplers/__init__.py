"""The lockstep samplers, one module per variant (registered in ``oymb.core.variants``)."""
