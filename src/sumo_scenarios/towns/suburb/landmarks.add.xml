<!-- Lane 0 of every edge with a sidewalk (netconvert's guess: streets up to 50 km/h) is the sidewalk; its car lanes start at 1. -->
<additional>
    <busStop id="bs_east" name="Oak Avenue" lane="EE_RE_1" startPos="150" endPos="180"/>
    <busStop id="bs_west" name="Elm Avenue" lane="RW_WW_1" startPos="150" endPos="180"/>
    <busStop id="bs_north" name="Hill Road" lane="NN_NE_1" startPos="150" endPos="180"/>
    <parkingArea id="pa_east" lane="RE_EE_1" startPos="120" endPos="180" roadsideCapacity="6"/>
    <parkingArea id="pa_south" lane="SS_RS_1" startPos="150" endPos="210" roadsideCapacity="6"/>
    <parkingArea id="pa_loop" lane="NE_NN_1" startPos="120" endPos="190" roadsideCapacity="7"/>
    <poi id="food_west" type="food_stall" lane="WW_RW_1" pos="150" posLat="-8"/>
    <poi id="food_north" type="food_stall" lane="RN_NN_1" pos="180" posLat="7"/>
    <poi id="gas_east" type="gas_station" lane="EE_RE_1" pos="260" posLat="-14"/>
    <poi id="gas_south" type="gas_station" lane="RS_SS_1" pos="200" posLat="16"/>
    <poi id="cafe_north" type="cafe" lane="NN_RN_1" pos="200" posLat="-8"/>
    <poi id="cafe_loop" type="cafe" lane="EE_NE_1" pos="200" posLat="10"/>
</additional>
