"""Pure numpy control core: model scaling, pole-placement gains, incremental PI law."""
