namespace cage::perception {}
