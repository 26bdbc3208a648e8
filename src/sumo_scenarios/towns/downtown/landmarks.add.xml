<!-- Lane 0 of every downtown edge is the sidewalk; cars use lanes 1 and 2. -->
<additional>
    <busStop id="bs_city_hall" name="City Hall" lane="W0_J00_1" startPos="70" endPos="100"/>
    <busStop id="bs_museum" name="Museum" lane="J21_J11_1" startPos="60" endPos="90"/>
    <busStop id="bs_central" name="Central" lane="S2_J20_1" startPos="70" endPos="100"/>
    <parkingArea id="pa_row2" lane="J02_J12_1" startPos="40" endPos="100" roadsideCapacity="6"/>
    <parkingArea id="pa_col0" lane="J00_J01_1" startPos="40" endPos="100" roadsideCapacity="6"/>
    <parkingArea id="pa_col1" lane="N1_J12_1" startPos="60" endPos="120" roadsideCapacity="6"/>
    <poi id="food_row0" type="food_stall" lane="J00_J10_1" pos="90" posLat="-9"/>
    <poi id="food_row1" type="food_stall" lane="J11_J01_2" pos="80" posLat="11"/>
    <poi id="gas_col2" type="gas_station" lane="J20_J21_1" pos="90" posLat="-15"/>
    <poi id="gas_row2" type="gas_station" lane="J12_J22_2" pos="80" posLat="15"/>
    <poi id="cafe_col1" type="cafe" lane="J11_J10_1" pos="80" posLat="-10"/>
    <poi id="cafe_row0" type="cafe" lane="J10_J20_2" pos="70" posLat="10"/>
</additional>
