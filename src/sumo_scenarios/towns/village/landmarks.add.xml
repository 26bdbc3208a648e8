<!-- Lane 0 of every edge with a sidewalk (netconvert's guess: streets up to 50 km/h) is the sidewalk; its car lanes start at 1. -->
<additional>
    <busStop id="bs_green" name="Village Green" lane="V0_T1_1" startPos="180" endPos="210"/>
    <busStop id="bs_church" name="Church" lane="T2_T1_1" startPos="150" endPos="180"/>
    <busStop id="bs_bridge" name="Bridge End" lane="T2_V3_0" startPos="500" endPos="530"/>
    <parkingArea id="pa_high" lane="T1_T2_1" startPos="120" endPos="190" roadsideCapacity="7"/>
    <parkingArea id="pa_mill" lane="TS1_T1_1" startPos="120" endPos="180" roadsideCapacity="6"/>
    <parkingArea id="pa_inn" lane="T1_V0_1" startPos="150" endPos="210" roadsideCapacity="6"/>
    <poi id="food_green" type="food_stall" lane="V0_T1_1" pos="280" posLat="-8"/>
    <poi id="food_north" type="food_stall" lane="TN2_T2_1" pos="150" posLat="8"/>
    <poi id="gas_bridge" type="gas_station" lane="V3_T2_0" pos="250" posLat="-14"/>
    <poi id="gas_south" type="gas_station" lane="T1_TS1_1" pos="160" posLat="19"/>
    <poi id="cafe_high" type="cafe" lane="T1_T2_1" pos="280" posLat="10"/>
    <poi id="cafe_church" type="cafe" lane="T2_T1_1" pos="260" posLat="-9"/>
</additional>
