"""The 3-D view of an arm (``modelgen view``): :mod:`.scene` builds the plain data of what is
drawn (links, joints, centres of mass, the wall, modes and replayed runs as frames) from the
model; :mod:`.render` draws it with plotly (an optional extra) into one offline HTML file."""
