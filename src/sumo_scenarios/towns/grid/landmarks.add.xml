<!-- Lane 0 of every edge with a sidewalk (netconvert's guess: streets up to 50 km/h) is the sidewalk; its car lanes start at 1. -->
<!-- Grid town landmarks. Edges are netgenerate's: A..D columns (x = 0..600), 0..3 rows (y = 0..600). -->
<additional>
    <busStop id="bs_a1a2" name="Maple St" lane="A1A2_1" startPos="90" endPos="120"/>
    <busStop id="bs_b0c0" name="Station" lane="B0C0_1" startPos="90" endPos="120"/>
    <busStop id="bs_d2d1" name="Harbour" lane="D2D1_1" startPos="90" endPos="120"/>
    <parkingArea id="pa_b1b2" lane="B1B2_1" startPos="80" endPos="140" roadsideCapacity="6"/>
    <parkingArea id="pa_c2b2" lane="C2B2_1" startPos="80" endPos="140" roadsideCapacity="6"/>
    <parkingArea id="pa_c0c1" lane="C0C1_1" startPos="80" endPos="140" roadsideCapacity="6"/>
    <poi id="food_a0a1" type="food_stall" lane="A0A1_1" pos="120" posLat="-8"/>
    <poi id="food_c1d1" type="food_stall" lane="C1D1_1" pos="110" posLat="13"/>
    <poi id="gas_c1c2" type="gas_station" lane="C1C2_1" pos="110" posLat="-14"/>
    <poi id="gas_b3a3" type="gas_station" lane="B3A3_1" pos="110" posLat="22"/>
    <poi id="cafe_b2c2" type="cafe" lane="B2C2_1" pos="120" posLat="-9"/>
    <poi id="cafe_d1d2" type="cafe" lane="D1D2_1" pos="110" posLat="16"/>
</additional>
