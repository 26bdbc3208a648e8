<additional>
    <busStop id="bs_east" name="Oak Avenue" lane="EE_RE_0" startPos="150" endPos="180"/>
    <busStop id="bs_west" name="Elm Avenue" lane="RW_WW_0" startPos="150" endPos="180"/>
    <busStop id="bs_north" name="Hill Road" lane="NN_NE_0" startPos="150" endPos="180"/>
    <parkingArea id="pa_east" lane="RE_EE_0" startPos="120" endPos="180" roadsideCapacity="6"/>
    <parkingArea id="pa_south" lane="SS_RS_0" startPos="150" endPos="210" roadsideCapacity="6"/>
    <parkingArea id="pa_loop" lane="NE_NN_0" startPos="120" endPos="190" roadsideCapacity="7"/>
    <poi id="food_west" type="food_stall" lane="WW_RW_0" pos="150" posLat="-8"/>
    <poi id="food_north" type="food_stall" lane="RN_NN_0" pos="180" posLat="7"/>
    <poi id="gas_east" type="gas_station" lane="EE_RE_0" pos="260" posLat="-14"/>
    <poi id="gas_south" type="gas_station" lane="RS_SS_0" pos="200" posLat="16"/>
    <poi id="cafe_north" type="cafe" lane="NN_RN_0" pos="200" posLat="-8"/>
    <poi id="cafe_loop" type="cafe" lane="EE_NE_0" pos="200" posLat="10"/>
</additional>
