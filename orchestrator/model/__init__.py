"""The body models: their interfaces declared once (:mod:`.interface`), the body's topology and
lumped masses (:mod:`.network`) and the hyperelastic tetrahedral law (:mod:`.material`, :mod:`.tet_network`) in
numpy, and the Modelica text generated from them (:mod:`.modelgen`, :mod:`.modelica`)."""
