<!-- Lane 0 of every edge with a sidewalk (netconvert's guess: streets up to 50 km/h) is the sidewalk; its car lanes start at 1. -->
<additional>
    <busStop id="bs_w" name="West Gate" lane="W_pe1_0" startPos="150" endPos="180"/>
    <busStop id="bs_mid" name="Market" lane="J2_pw1_0" startPos="120" endPos="150"/>
    <busStop id="bs_e" name="East End" lane="J3_E_0" startPos="150" endPos="180"/>
    <parkingArea id="pa_w" lane="W_pe1_0" startPos="230" endPos="300" roadsideCapacity="7"/>
    <parkingArea id="pa_e" lane="E_pw3_0" startPos="120" endPos="190" roadsideCapacity="7"/>
    <parkingArea id="pa_n2" lane="N2_J2_1" startPos="120" endPos="180" roadsideCapacity="6"/>
    <poi id="food_w" type="food_stall" lane="W_pe1_0" pos="100" posLat="-8"/>
    <poi id="food_e" type="food_stall" lane="J3_E_0" pos="280" posLat="13"/>
    <poi id="gas_mid" type="gas_station" lane="J1_pe2_0" pos="150" posLat="-14"/>
    <poi id="gas_e" type="gas_station" lane="E_pw3_0" pos="250" posLat="22"/>
    <poi id="cafe_mid" type="cafe" lane="J2_pw1_0" pos="200" posLat="-9"/>
    <poi id="cafe_s1" type="cafe" lane="S1_J1_1" pos="150" posLat="10"/>
</additional>
