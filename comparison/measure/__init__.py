"""What is measured from a snapshot or an event table: packing fractions, supports and
arches, power-law fits, plateaus, finite-size scaling.  Depends on ``engine_api`` only."""
